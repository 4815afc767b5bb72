"""Model predictive control on the compiled driveline models (docs/mpc.md).

:mod:`ems.mpc.model` (exact discretisation, named outputs) -> :mod:`ems.mpc.linear` (condensed
dense QP, CasADi conic) and :mod:`ems.mpc.nonlinear` (ipopt), :mod:`ems.mpc.kalman` (state and
road-load estimate), :mod:`ems.mpc.antijerk` (drivability MPC on a flexible drive shaft).
"""
