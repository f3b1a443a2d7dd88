state: ct
motion: {q_speed: 0.05, q_turn_rate: 0.002}
prior:
  mean: [0, 0, 8, 3.14, 0.05]
  std: [2, 2, 0.5, 0.1, 0.02]
sensors:
  gyro:
    type: yaw_rate
    std: [0.005]
    bias: {model: random_walk, q: 1.0e-6, prior_std: [0.02]}
    scale: {model: constant, prior_std: [0.01]}
  integrated:
    type: heading_change
    std: [0.01]
    bias: {model: constant}
    loss: {type: cauchy, scale: 1}
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
