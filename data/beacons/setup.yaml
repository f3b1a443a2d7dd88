# (d) constant velocity seen by ranges from three beacons at known positions.
state: cv
motion: {q: 0.1}
prior:
  t: 0.0
  mean: [10, 10, 1, 0.5]
  std: [3, 3, 0.5, 0.5]
sensors:
  beacon_a:
    type: range
    position: [0, 0]
    std: [0.3]
    rate: 1.0
  beacon_b:
    type: range
    position: [60, 0]
    std: [0.3]
    rate: 1.0
  beacon_c:
    type: range
    position: [30, 50]
    std: [0.3]
    rate: 1.0
