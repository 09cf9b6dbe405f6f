"""Click commands of the ``hil`` CLI, one module per command."""
