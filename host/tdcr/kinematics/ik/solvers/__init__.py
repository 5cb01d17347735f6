"""IK solvers: a closed-form single-segment guess and a projected Levenberg-Marquardt refiner."""
