"""An example quadpath plugin: a look-ahead pursuit follower and a trefoil-knot path, written against
``guidance.api`` only (quadpath's README, *Write your own follower*)."""
