# The benchmarks' cv workload (bench/batch_bench, large_log_bench,
# scaling_bench): a gnss receiver with a correlated 2 x 2 R, 1 Hz.
state: cv
motion: {q: 0.05}
prior:
  t: 0.0
  mean: [100, 50, 1, 0.5]
  std: [5, 5, 1, 1]
sensors:
  gnss:
    type: gnss_position
    R: [[2.25, 0.5], [0.5, 2.25]]
