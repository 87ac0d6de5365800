#!/usr/bin/env python3
"""Tokenizer regression fixture for crates/ragdrive-metrics.

Runs pycocoevalcap's PTBTokenizer (Stanford CoreNLP 3.4.1, the exact call
COCOEvalCap makes) over hand-made probe lines and over deterministic random
concatenations of tricky fragments (abbreviations, contractions, URLs,
numbers, quotes, brackets, glued words), all in ONE call so the lexer's
look-across-lines behaviour is exercised, and writes
fixtures/scoring/tokenizer_cases.json = {"lines": [...], "tokens": [...]}.
The Rust test `tokenizer_cases` checks every line token for token.
Run: /opt/refenv/bin/python tools/scoring/probe_tokenizer.py
"""
import json
import os
import random

from pycocoevalcap.tokenizer.ptbtokenizer import PTBTokenizer

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "fixtures", "scoring", "tokenizer_cases.json")
SEEDS = [1, 2]
LINES_PER_SEED = 400

# Probe lines used to pin down 3.4.1's rules (one per line; the "x" lines
# separate cases whose outcome depends on the following line).
HANDMADE = [
"stopped etc.",
"The car",
"at the U.S. The car",
"etc. the",
"in the U.S.",
"gonna wanna gotta lemme gimme dunno 'tis 'twas",
"mid-1990s -5 -5.5 5-6 10-15 mph 3-way -lane",
"re-enter pre-school non-stop e-mail x-ray",
"f-ing sh*t c++ c# :) ;-) :D",
"www.google.com http://a.com/b foo@bar.com",
"#hashtag @user 2014-05-05T10:10:10Z 30°F",
"file.txt README.md",
"ca. 5 approx. 5 No. 5 fig. 2 So. Africa pty. ltd.",
"E! OK! Yahoo!",
"\"a\" 'a' ''b'' c'' \"5\"",
"the 90s '90s rock'n'roll don'ts y'know",
"I.  A. B. c.",
"Mr. Smith etc. and etc.",
"a...b .... . . . x",
"a--b --- ---- ----- -",
"the car was going 25mph.",
"the car's lights, it's dark.",
"Dr. No",
"etc.",
"x",
"``c''",
"x",
"c.",
"x",
"I.",
"x",
"c. d",
"x",
"a...b",
"x",
"'tis",
"x",
"it's",
"x",
"car's",
"x",
"cars'",
"x",
"don't",
"x",
"can't.",
"x",
"won't,",
"x",
"CAN'T",
"x",
"she'd've",
"x",
"a.b.c",
"x",
"U.S.A.",
"x",
"e.g. the",
"x",
"i.e., the",
"x",
"No. 5",
"x",
"5.5km",
"x",
"1/2 3/4 5 1/2",
"x",
"3-4 car-5 5-car",
"x",
"1.5-2 m/s",
"x",
"km/h",
"x",
"50km/h",
"x",
"10:30am",
"x",
"the car stops. then it goes",
"x",
"The car stops.Then",
"x",
"lane-change.",
"x",
"stop!",
"x",
"why?",
"x",
"(left)",
"x",
"e-mail.",
"x",
"-5",
"x",
"a -5 b",
"x",
"5 - 3",
"x",
"\"x\"",
"x",
"o'clock",
"x",
"ma'am",
"x",
"there're",
"x",
"speeds 20 300 400 and 123-456-7890 and 12 345 678 (650) 555-1234",
"x",
"at U.S. Did it",
"x",
"U.S. Who",
"x",
"U.S. How",
"x",
"the Rd. The",
"x",
"Ave. The",
"x",
"ft. The",
"x",
"no. The",
"x",
"sr. The",
"x",
"Mt. The",
"x",
"st. The",
"x",
"dept. The",
"x",
"blvd. The",
"x",
"car., then",
"x",
"a | b \\ c ~ d ^ e + f % g & h = i == j",
"x",
"🚗 car",
"x",
"smile :) ok",
"x",
"x_x a_b __ ## @@ **",
"x",
"it's",
"it's.",
"x",
"‘quoted’ “double” – en — em … ellipsis",
"x",
"5 7/8 and 1-1/2",
"x",
"1st 2nd 3rd 4th",
"x",
"5’s",
"x",
"US$5 $ 5 €5 £5",
"x",
"can not",
"x",
"won't've",
"x",
"they'd",
"x",
"I'm",
"x",
"Let's",
"x",
"o'neil",
"x",
"rock 'n' roll",
"x",
"James' car",
"x",
"it'S",
"x",
"IT'S",
"x",
"DON'T",
"x",
"y'all",
"x",
"'em",
"x",
"the '60s",
"x",
"I'll",
"x",
"wasn't",
"x",
"ain't",
"x",
"c'mon",
"x",
"gonna.",
"x",
"Gonna",
"x",
"GONNA",
"o’clock",
"naïve-car",
"d’Avignon",
"O'Neil-Smith",
"x",
"isn’t",
"it’s",
"cafe-au-lait.",
"a-b-c, d"
]

FRAGMENTS = ["The","car","car's","it's","don't","can't","won't","isn't","they're","we've","I'm","you'll","he'd","cars'","James'",
"U.S.","etc.","Mr.","St.","Rd.","Ave.","e.g.","i.e.","a.m.","p.m.","No.","vs.","approx.","Inc.","Dr.",
"slows","down","because","the","light","turns","red",",",".","!","?",";",":","-","--","...","'","\"","(",")","[","]","{","}",
"well-known","left-turn","4-way","stop-sign","U-turn","re-enter","3.5","10,000","25mph","50km/h","5-10","1/2","2:30","-5","+3",
"10%","$5","#1","&","&amp;","a/b","x_y","@","*","=","<",">","|","~","^","’s","“quoted”","—","–","…","é","naïve","café",
"A","I","a","an","Then","The","THE","CAR","Speed:","3.21","Course:","-0.5","1990s","'90s","o'clock","y'all","gonna","cannot",
"www.example.com","http://x.org/a?b=c","foo@bar.com","20","300","4000","555-1234","(650)","5 7/8","ltd.","pty.","Co.","so","no",
"\t","  ","stop.Then","car.The","up.then",":)",";)",":-(","lane;","3rd","1st","km.","mph.","m/s","s.t.","a.b","U.K.","hasn't","shouldn't've"]


def fuzz_lines(seed):
    rng = random.Random(seed)
    lines = []
    for _ in range(LINES_PER_SEED):
        s = ""
        for _ in range(rng.randint(0, 12)):
            s += rng.choice(FRAGMENTS) + rng.choice([" ", " ", " ", " ", "", "  "])
        if rng.random() < 0.3:
            s = s.strip()
        lines.append(s)
    return lines


def main():
    lines = HANDMADE + [l for seed in SEEDS for l in fuzz_lines(seed)]
    captions = {i: [{"caption": line}] for i, line in enumerate(lines)}
    tokenized = PTBTokenizer().tokenize(captions)
    assert len(tokenized) == len(lines), "toolkit lost lines"
    with open(OUT, "w") as f:
        json.dump({"lines": lines, "tokens": [tokenized[i][0] for i in range(len(lines))]}, f, indent=0, ensure_ascii=False)
        f.write("\n")
    print("wrote %d cases to %s" % (len(lines), OUT))


if __name__ == "__main__":
    main()
