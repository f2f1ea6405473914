%YAML:1.0
---YAML:1.0
----
image_width: 611111111114-
image_width: 6111111111141