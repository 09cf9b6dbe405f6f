"""Link transports: one short module per protocol."""
