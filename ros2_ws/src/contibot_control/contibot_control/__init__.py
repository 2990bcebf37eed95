"""contibot_control: control laws (PD, SMC, PD+FSMC, CTC), reference and their nodes."""
