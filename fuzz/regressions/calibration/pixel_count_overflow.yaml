%YAML:1.0
---
image_width: 64040
image_height: 41801
M1: !!opencv-ma: [ 8,  . ]
