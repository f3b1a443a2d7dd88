# (b) constant velocity: a range-bearing radar at thees.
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
    rate: 2.5
  gnssÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿ:
    type: gnss_position
    std: [1.5, 1.5]
    bias: {model: constant, prior_std: [5, 5]}
    rate: 1.0
