"""Global line map building by fusion of local models (dissertation chapter 6)."""
