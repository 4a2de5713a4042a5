# The simulator benchmark world: the scene of ../shared/bench/irsim_world.yaml in this
# simulator's world-file format (bench/sim_speed.py runs both). A 12 x 12 m room, 2 robots
# (radius 0.2 m, 360-beam 360-degree 10 m LiDAR set by the benchmark's SimConfig), 6 static
# obstacles of mixed shapes and 8 people walking between the ir-sim start and goal points.
name: bench_irsim
polygons:
  - vertices: [[0, 0], [12, 0], [12, 12], [0, 12]]
obstacles:
  - {shape: square, center: [5, 5], size: [1.0, 1.0], height: 0.8}
  - {shape: rectangle, center: [7.5, 8], size: [2.0, 0.6], yaw: 0.5, height: 0.5}
  - {shape: round, center: [3, 9.5], size: [1.2, 1.2], height: 1.0}
  - {shape: round, center: [9, 2], size: [0.8, 0.8], height: 2.0}
  - {shape: square, center: [2, 3.5], size: [0.8, 0.8], height: 1.2}
  - {shape: rectangle, center: [10, 10], size: [1.5, 0.5], yaw: 1.0, height: 2.1}
people:
  - {position: [3, 3], behaviour: walking, waypoints: [[9, 9], [3, 3]], speed: 1.0, radius: 0.25}
  - {position: [4, 8], behaviour: walking, waypoints: [[8, 4], [4, 8]], speed: 1.0, radius: 0.25}
  - {position: [6, 2], behaviour: walking, waypoints: [[6, 10], [6, 2]], speed: 1.0, radius: 0.25}
  - {position: [8, 6], behaviour: walking, waypoints: [[2, 6], [8, 6]], speed: 1.0, radius: 0.25}
  - {position: [9, 9], behaviour: walking, waypoints: [[3, 3], [9, 9]], speed: 1.0, radius: 0.25}
  - {position: [2, 6], behaviour: walking, waypoints: [[10, 6], [2, 6]], speed: 1.0, radius: 0.25}
  - {position: [6, 10], behaviour: walking, waypoints: [[6, 2], [6, 10]], speed: 1.0, radius: 0.25}
  - {position: [10, 3], behaviour: walking, waypoints: [[3, 9], [10, 3]], speed: 1.0, radius: 0.25}
robots:
  - {pose: [1, 1, 0], goal: [11, 11]}
  - {pose: [1, 11, 0], goal: [11, 1]}
