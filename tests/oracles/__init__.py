"""Independent Python twins of the C runtime (history stack, GP window, online schedule): test oracles."""
