"""The optimal binocular gaze of Ghosh & Athukorallage (seed 002), to come: human-like gaze
shifts a binocular head is asked to perform.

Takes in fixation points (in eye separations, as the paper). Gives out minimum-energy gaze
shifts on LBIN (Listing's law with binocular coplanarity, solved as a boundary-value problem),
their pyramid-based lookup table, the Tait-Bryan / Fick / Helmholtz gimbals and the torque
transformer; the dynamics stage turns a shift into a design motion. It imports no other stage.
Empty so far: nothing here is used.
"""
