# (a) constant velocity seen by one GNSS receiver at 1 Hz.
state: cv
motion: {q: 0.5}
prior:
  t: 0.0
  mean: [0, 0, 5, 2]
  std: [2, 2, 1, 1]
sensors:
  gnss:
    type: gnss_position
    R: [[4.0, 0.5], [0.5, 3.0]]
    rate: 1.0
