"""Signal tools that several agents share: segmentation of demonstrations from the joint stream,
dynamic time warping, and the confidence of a nearest-neighbour decision.

Pure and synchronous, no Zenoh: the perception agent and the third agent both cut demonstrations
out of the joint stream and compare motions, and neither may import the other.
"""
