"""Bilateral controllers and what they are made of: the nominal model, the observers. No MuJoCo here."""
