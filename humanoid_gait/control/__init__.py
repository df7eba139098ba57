"""Control laws: optimal predictive control (OPC) and computed torque."""
