"""Baseline motion/force laws beside the paper's VSA law, on the same estimated model.

Each module is one law with its own gain table (ROS parameter names ``<law>.<symbol>``):
:mod:`.hybrid_pi` (Raibert-Craig hybrid position/force control with a PI force loop),
:mod:`.impedance` (task-space admittance: a mass-spring-damper reference moved by the force
error, tracked by computed torque) and :mod:`.arc` (adaptive robust control in the spirit of
Yao and Tomizuka: the VSA structure with a smooth robust term and projection). They share
:mod:`.common` (the task-space frame of one measurement, the gain tables, the result).
"""
