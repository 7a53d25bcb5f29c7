"""The learned safety monitor (Q, V, fallback policy) and the safety filters built on it."""
