"""The safety envelope: limits independent of every controller, configured in TOML."""

from hil.safety.config import EnvelopeConfig, EnvelopeConfigError, load_envelope, tightened_by
from hil.safety.envelope import Intervention, SafetyEnvelope

__all__ = ["EnvelopeConfig", "EnvelopeConfigError", "Intervention", "SafetyEnvelope", "load_envelope", "tightened_by"]
