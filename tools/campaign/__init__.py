"""Fault and attack campaigns: cases, their pass/fail criteria, and the runner of many cases.

Shared by the jitter suite (``tools.jitter``) and the study's security section
(``tools.study.report_security``); imports only :mod:`tools.common`.
"""
