"""contibot_model: the continuum robot's model, free of ROS.

The equations of motion (``equations``: plain arithmetic on six components, the one
source the numpy and the compiled paths share), the parameters and model operations
(``dynamics``), the integrators, the compiled kernels (``compiled``, numba), the
stepping plant (``plant``, ``batch``), its disturbance and actuator models, and the
joint and force names. The simulator, the control laws, the analysis and the viewer
all import the model from here.
"""
