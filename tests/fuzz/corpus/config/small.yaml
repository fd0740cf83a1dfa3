detect:
  min_neighbors: 4
run:
  pace: fast
