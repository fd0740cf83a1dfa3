# Module capture
