"""Typed LLM queries: one class per question an agent asks.

A query carries its inputs; a chat MLLM renders it with the prompt template
``conf/prompts/<kind>.txt`` (``string.Template`` syntax: ``$name``) filled from
`variables()` plus the images from `images()`, and turns the reply into the typed answer
with `parse()`; the offline reasoner answers the same query object directly. `parse` raises
`ParseError` on a reply it cannot use; after the configured re-asks the LLM returns
`fallback()`.
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np


class ParseError(ValueError):
    """The model's reply does not answer the query."""


class Query:
    """Base of every typed query."""

    kind: ClassVar[str] = ""

    def variables(self) -> dict[str, str]:
        """Template variables (strings) for the prompt."""
        return {}

    def images(self) -> dict[str, np.ndarray]:
        """Named RGB images sent with the prompt, in order."""
        return {}

    def parse(self, text: str) -> Any:
        """The typed answer from a model's reply; raises ParseError."""
        raise NotImplementedError

    def fallback(self) -> Any:
        """The answer used when every attempt failed to parse."""
        raise NotImplementedError
