"""Problem (17): the task, the augmented system, node constraints, the compiled kernels, and the
dense trajectory and continuous-time verification of a solution."""
