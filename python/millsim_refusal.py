"""The exception both adapters raise when MuJoCo or Pinocchio refuses a model.

Its message is one line that names the element at fault (a link, a joint, an XML element)
and nothing else: the Rust side (`src/plant/mod.rs`) shows it after the file name as it is,
without the exception type or a traceback. Any other exception out of an adapter is a fault
of the adapter or of its caller, not of the model.
"""


class ModelRefused(ValueError):
    """MuJoCo or Pinocchio refused the model; the message is one line naming the element."""
