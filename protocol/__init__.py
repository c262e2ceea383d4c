"""The contract between companion and simhost: geometry and frames, messages, keys, transports."""
