state: cv
motion: {q: 0.5}
prior:
  t: 10.5
  mean: [0, 0, 5, 2]
  cov: [[4, 0, 0.1, 0], [0, 4, 0, 0.1], [0.1, 0, 1, 0], [0, 0.1, 0, 1]]
sensors:
  gnss:
    type: gnss_position
    R: [[4.0, 0.5], [0.5, 3.0]]
    bias: {model: constant, value: [1.5, -0.5], cov: [[0.1, 0.01], [0.01, 0.2]]}
    loss: {type: huber, scale: 3.0}
    gate: 0.999
    rate: 2
  beacon7:
    type: range
    position: [12.5, -3.0]
    R: [[0.04]]
    scale: {model: constant, prior_std: [0.1]}
  radar:
    type: range_bearing
    std: [0.5, 0.01]
    bias: {model: random_walk, q: [[1.0e-4, 0], [0, 1.0e-6]], prior_std: [1, 0.1]}
  compass:
    type: bearing
    position: [1, 2]
    std: 0.02
  wheel:
    type: speed
    std: [0.1]
    scale: {model: constant, value: [0.02]}
  odo:
    type: distance
    std: [0.2]
    bias: {model: none}
