"""What runs on top of the library: the viewer and its live simulations."""
