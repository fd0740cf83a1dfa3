%YAML:1.0
-----------------opencv-matrix
2 D--: !!opencv-matrix
2 D2 iol:$s