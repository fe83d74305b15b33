"""The browser labeller: label a camera folder's frames on rlseg's own superpixels
(:mod:`.session`), served on the loopback interface (:mod:`.server`)."""
