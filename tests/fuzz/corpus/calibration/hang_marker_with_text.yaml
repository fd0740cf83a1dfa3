%YAML:1.0
---@image: 640
i-/-e_height: 480
units: m
M1: ! cols:s:+ 3
   col