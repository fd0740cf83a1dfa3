detect: [1, 2]
