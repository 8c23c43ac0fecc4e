# HG-DAgger: the expert takes over when unsafe, hands back when safe; only its recoveries are labelled.
name: hgdagger
