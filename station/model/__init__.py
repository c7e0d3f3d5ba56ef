"""The controller's model of the vehicle (MODEL.md in CasADi) and the C code generation of
its functions."""
