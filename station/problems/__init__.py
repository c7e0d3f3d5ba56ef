"""The optimal-control problems (MHE, MPC, the whole-flight performance bound), their
settings and the solver back ends that solve them."""
