# The benchmarks' cv + gnss + radar workload (bench/batch_bench,
# scaling_bench, tools/performance_table.py's whole-process run): cv_gnss.yaml
# and a range-bearing radar at the origin, both at 1 Hz.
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
  radar:
    type: range_bearing
    position: [0, 0]
    std: [0.5, 0.01]
