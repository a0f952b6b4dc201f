# A transition of the task FSA: T[from, to] = 1.
string from_node
string to_node
uint32 count                     # how many exemplar transitions support it
