%YAML:1.0---ncv-
   rows: 1
 99e-_heig0000000000
---