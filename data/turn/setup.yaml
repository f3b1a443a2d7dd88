# (c) coordinated turn: a gyroscope (yaw rate, random-walk bias) at 10 Hz,
# GNSS at 1 Hz and a wheel-speed encoder at 5 Hz.
state: ct
motion: {q_speed: 0.05, q_turn_rate: 0.002}
prior:
  t: 0.0
  mean: [0, 0, 8, 0.5, 0.05]
  std: [2, 2, 0.5, 0.1, 0.02]
sensors:
  gyro:
    type: yaw_rate
    std: [0.005]
    bias: {model: random_walk, q: 1.0e-6, prior_std: [0.02]}
    rate: 10.0
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
    rate: 1.0
  wheel:
    type: speed
    std: [0.1]
    rate: 5.0
