"""Pictures: offscreen GL backend, videos and stills, figures."""
