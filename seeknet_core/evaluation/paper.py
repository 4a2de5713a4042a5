"""The paper's reported numbers (Tables I and II), to print beside ours. Percent.

Transcribed from the paper's LaTeX source (``tab:amodalres`` and ``tab:covidres``); ``None``
where the paper prints "-". The paper reports only the 80/160/320 ms horizons and gives no
confidence intervals or episode counts.
"""

from __future__ import annotations

# (training, testing) -> {column: value}
TABLE1: dict[tuple[str, str], dict[str, float | None]] = {
    ("Passive", "Passive"): {
        "acc_cls": 87.5, "miou": 72.4, "acc_tr": 71.5,
        "acc_80ms": None, "acc_160ms": None, "acc_320ms": None,
    },
    ("ShortestPath", "Passive"): {
        "acc_cls": 87.4, "miou": 72.5, "acc_tr": 71.6,
        "acc_80ms": 87.6, "acc_160ms": 88.3, "acc_320ms": 90.1,
    },
    ("ShortestPath", "RandomPath"): {
        "acc_cls": 87.5, "miou": 72.6, "acc_tr": 71.5,
        "acc_80ms": 87.8, "acc_160ms": 88.2, "acc_320ms": 89.1,
    },
    ("ShortestPath", "ShortestPath"): {
        "acc_cls": 87.7, "miou": 72.5, "acc_tr": 71.4,
        "acc_80ms": 87.9, "acc_160ms": 88.1, "acc_320ms": 89.8,
    },
    ("ShortestPath", "SeekNet"): {
        "acc_cls": 87.6, "miou": 72.6, "acc_tr": 71.6,
        "acc_80ms": 88.2, "acc_160ms": 89.1, "acc_320ms": 90.3,
    },
    ("SeekNet", "SeekNet"): {
        "acc_cls": 87.6, "miou": 72.5, "acc_tr": 72.6,
        "acc_80ms": 88.3, "acc_160ms": 89.7, "acc_320ms": 90.5,
    },
}  # fmt: skip

# Table II (COVID-19 screening): (training, testing) -> {column: value}
TABLE2: dict[tuple[str, str], dict[str, float | None]] = {
    ("Passive", "Passive"): {
        "acc_cls": 87.4, "miou": 72.5, "acc_tr": 71.6, "acc_c19": 67.2,
        "acc_80ms": None, "acc_160ms": None, "acc_320ms": None,
    },
    ("SeekNet", "SeekNet"): {
        "acc_cls": 87.9, "miou": 72.9, "acc_tr": 72.7, "acc_c19": 71.3,
        "acc_80ms": 88.1, "acc_160ms": 88.5, "acc_320ms": 89.1,
    },
}  # fmt: skip
