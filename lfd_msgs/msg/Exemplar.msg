# An exemplar of an FSA node: one demonstration segment (thesis Ch. 5.3.2).
Segment segment                  # where it comes from, its motion category and coordinate frame
string previous_node             # FSA node of the previous segment (or "START")
string next_node                 # FSA node of the next segment (or "END")
uint32 length                    # number of steps
DemonstrationStep first_observation
DemonstrationStep final_observation
