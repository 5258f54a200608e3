"""Bridges to other tools: python-control (:mod:`wmrtrack.interop.control`)."""
