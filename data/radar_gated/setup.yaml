# (b) constant velocity: a range-bearing radar at the origin at 2 Hz, and a
# GNSS receiver at 1 Hz with a constant offset that the smoother estimates.
state: cv
motion: {q: 0.2}
prior:
  t: 0.0
  mean: [40, -30, -2, 3]
  std: [5, 5, 2, 2]
sensors:
  radar:
    type: range_bearing
    position: [0, 0]
    std: [0.5, 0.01]
    rate: 2.0
  gnss:
    type: gnss_position
    std: [1.5, 1.5]
    bias: {model: constant, prior_std: [5, 5]}
    gate: 0.999
    rate: 1.0
