"""Scenario configs: one typed dataclass per controller, reference, estimator
and actuator choice, registered by ``type`` (`cmd_drake.config.registry`).

The configs are data plus the hooks the wiring layer (`cmd_drake.diagram`)
calls; the systems they make live in `cmd_drake.systems`.
"""

from cmd_drake.config.registry import (
                                       CONFIG_MODULES,
                                       CONTROLLERS,
                                       ESTIMATORS,
                                       REFERENCES,
                                       ControllerConfig,
                                       ControllerConfigBase,
                                       EstimatorConfig,
                                       ReferenceConfig,
                                       ReferenceConfigBase,
                                       load_registry,
                                       register_controller,
                                       register_estimator,
                                       register_reference,
)

__all__ = ["CONFIG_MODULES", "CONTROLLERS", "ESTIMATORS", "REFERENCES", "ControllerConfig",
           "ControllerConfigBase", "EstimatorConfig", "ReferenceConfig", "ReferenceConfigBase",
           "load_registry", "register_controller", "register_estimator", "register_reference"]
