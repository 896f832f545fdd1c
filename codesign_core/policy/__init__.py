"""Behaviour policy (docs/design.md §6): GCAPCN encoder, context, attention decoder, talent network, critic.

Pure torch modules; the encoder runs once per instance (its input is static per episode), the decoder
once per decision, so callers can cache encodings (docs/design.md §7).
"""
