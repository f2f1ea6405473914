%YAML:1.0
---YAML:1.0
114-
im‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰‰<opencv_storage>‰‰‰‰‰‰age_width: 61111%11111W1