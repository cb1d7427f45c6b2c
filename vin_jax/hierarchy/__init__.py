"""The four-rooms hierarchy (paper section 2.7): the 9 options, sub-controller VINs in room
windows, the large-kernel metacontroller, the SMDP expert, its data, training and evaluation."""
