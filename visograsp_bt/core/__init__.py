"""Value types and geometry shared by every layer."""
