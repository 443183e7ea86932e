"""Formation MPC of the paper (Saska et al., 2017): arc model, problems, formation, solvers."""
