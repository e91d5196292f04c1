"""cardswipe_drake: a Drake simulation of a Barrett WAM learning to slide a magnetic card
through a card reader from proprioception alone (after "Learning to Slide a Magnetic Card
Through a Card Reader")."""
