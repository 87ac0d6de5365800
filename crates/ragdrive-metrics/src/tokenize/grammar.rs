//! The PTBLexer rules of Stanford CoreNLP 3.4.1 (the jar pycocoevalcap runs),
//! transcribed from `PTBLexer.flex` into Rust regex syntax.
//!
//! The 3.4.1 source is not shipped in the jar; the rule set below follows
//! the public `PTBLexer.flex` of CoreNLP 3.7/3.8 with the rules that did not
//! yet exist in 3.4.1 removed or reverted, as established by running the
//! 3.4.1 jar (`tools/scoring/probe_tokenizer.py`): no `dunno`, no bang words
//! (`E!`), no swearing, ISO dates or degree rules, `=` is a single-character
//! token, `ABBREV1`'s `Rd`, `Blvd` and `Sr` still duplicate the sentence-final
//! period, `approx.` is not an abbreviation, and the sentence-final acronym
//! rule only knows the 2009 word list.
//!
//! JFlex's `%caseless` makes literal characters case-insensitive but leaves
//! character classes alone; literals are therefore wrapped in `(?i:...)`
//! while classes such as `[A]bout` stay case-sensitive, exactly as upstream.

use super::engine::Rule;

/// What a rule does with its matched text (the JFlex action).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Action {
    /// The token is the matched text.
    Keep,
    /// Whitespace or a deleted character: no token.
    Skip,
    /// A line break: ends the current caption (`-preserveLines`).
    Newline,
    /// The token is a fixed string (brackets, dashes).
    Replace(&'static str),
    /// `yypushback(n)`: the last `n` characters are lexed again.
    PushBack(usize),
    /// Soft hyphens (U+00AD) are removed.
    RemoveSoftHyphens,
    /// LaTeX quote normalisation; `true` when the quote probably opens.
    Quote(bool),
    /// Any ellipsis becomes `...`.
    Ellipsis,
    /// A run of hyphens: 3 or 4 become `--`.
    Hyphens,
    /// `&amp;` becomes `&`.
    Ampersand,
    /// Spaces inside the token become U+00A0 (fractions).
    NonBreakingSpace,
    /// SGML tag: spaces and newlines inside become U+00A0.
    Sgml,
    /// Phone number: spaces to U+00A0 and parentheses to -LRB-/-RRB-.
    Phone,
    /// Smiley: parentheses to -LRB-/-RRB-.
    Smiley,
    /// Currency symbols to `$`, `#` or `cents`.
    Currency,
    /// Composed fractions (U+00BC ...) spelled out as `1/4` etc.
    Fraction,
    /// Sentence-final acronym: `U.S.` then `.` again; `I.` becomes `I` then `.`.
    Acronym,
    /// Sentence-final ABBREV1 (`etc.`): the token keeps its period and the
    /// period is returned again as its own token.
    Abbrev1,
}

/// Named sub-expressions, referenced as `{NAME}` (JFlex macros).
const MACROS: &[(&str, &str)] = &[
    (
        "SGML1",
        r#"<(?:[!?][A-Za-z\-][^>\r\n]*|[A-Za-z][A-Za-z0-9_:.\-]*(?:[ ]+(?:[A-Za-z][A-Za-z0-9_:.\-]*|[A-Za-z][A-Za-z0-9_:.\-]*[ ]*=[ ]*(?:'[^']*'|"[^"]*"|[A-Za-z][A-Za-z0-9_:.\-]*)))*[ ]*/?|/[A-Za-z][A-Za-z0-9_:.\-]*)[ ]*>"#,
    ),
    ("SPMDASH", r"&(?i:MD|mdash|ndash);|[\x{0096}\x{0097}\x{2013}\x{2014}\x{2015}]"),
    ("SPAMP", r"&(?i:amp);"),
    ("SPPUNC", r"&(?:(?i:HT|TL|UR|LR|QC|QL|QR|odq|cdq)|#[0-9]+);"),
    ("SPLET", r"&[aeiouAEIOU](?i:acute|grave|uml);"),
    ("SPACE", r"[ \t\x{00A0}\x{2000}-\x{200A}\x{3000}]"),
    ("SPACES", r"{SPACE}+"),
    ("NEWLINE", r"\r\n|[\r\n\x{2028}\x{2029}\x{000B}\x{000C}\x{0085}]"),
    ("SPACENL", r"{SPACE}|{NEWLINE}"),
    ("SPACENLS", r"(?:{SPACENL})+"),
    ("SENTEND1", r"{SPACENL}(?:{SPACENL}|\p{Lu}|{SGML1})"),
    ("DIGIT", r"[\p{Nd}\x{07C0}-\x{07C9}]"),
    ("ALNUM", r"[\p{Alphabetic}\p{Nd}]"),
    ("DATE", r"{DIGIT}{1,2}[\-/]{DIGIT}{1,2}[\-/]{DIGIT}{2,4}"),
    // 3.4.1 still lets a number start with a colon (`:10:10`), as in 2009.
    ("NUM", r"{DIGIT}+|{DIGIT}*(?:[.:,\x{00AD}\x{066B}\x{066C}]{DIGIT}+)+"),
    ("NUMBER", r"[\-+]?(?:{NUM})"),
    (
        "SUBSUPNUM",
        r"[\x{207A}\x{207B}\x{208A}\x{208B}]?(?:[\x{2070}\x{00B9}\x{00B2}\x{00B3}\x{2074}-\x{2079}]+|[\x{2080}-\x{2089}]+)",
    ),
    ("FRAC", r"(?:{DIGIT}{1,4}[\- \x{00A0}])?{DIGIT}{1,4}(?:\\?/|\x{2044}){DIGIT}{1,4}"),
    ("FRAC2", r"[\x{00BC}\x{00BD}\x{00BE}\x{2153}-\x{215E}]"),
    ("DOLSIGN", r"[A-Z]*\$|#"),
    (
        "DOLSIGN2",
        r"[\x{00A2}\x{00A3}\x{00A4}\x{00A5}\x{0080}\x{20A0}\x{20AA}\x{20AC}\x{20B9}\x{060B}\x{0E3F}\x{20A4}\x{FFE0}\x{FFE1}\x{FFE5}\x{FFE6}]",
    ),
    (
        "LETTER",
        r"[\p{L}\x{00AD}\x{0237}-\x{024F}\x{02C2}-\x{02C5}\x{02D2}-\x{02DF}\x{02E5}-\x{02FF}\x{0300}-\x{036F}\x{0370}-\x{037D}\x{0384}\x{0385}\x{03CF}\x{03F6}\x{03FC}-\x{03FF}\x{0483}-\x{0487}\x{04CF}\x{04F6}-\x{04FF}\x{0510}-\x{0525}\x{055A}-\x{055F}\x{0591}-\x{05BD}\x{05BF}\x{05C1}\x{05C2}\x{05C4}\x{05C5}\x{05C7}\x{0615}-\x{061A}\x{063B}-\x{063F}\x{064B}-\x{065E}\x{0670}\x{06D6}-\x{06EF}\x{06FA}-\x{06FF}\x{070F}\x{0711}\x{0730}-\x{074F}\x{0750}-\x{077F}\x{07A6}-\x{07B1}\x{07CA}-\x{07F5}\x{07FA}\x{0900}-\x{0903}\x{093C}\x{093E}-\x{094E}\x{0951}-\x{0955}\x{0962}-\x{0963}\x{0981}-\x{0983}\x{09BC}-\x{09C4}\x{09C7}\x{09C8}\x{09CB}-\x{09CD}\x{09D7}\x{09E2}\x{09E3}\x{0A01}-\x{0A03}\x{0A3C}\x{0A3E}-\x{0A4F}\x{0A81}-\x{0A83}\x{0ABC}-\x{0ACF}\x{0B82}\x{0BBE}-\x{0BC2}\x{0BC6}-\x{0BC8}\x{0BCA}-\x{0BCD}\x{0C01}-\x{0C03}\x{0C3E}-\x{0C56}\x{0D3E}-\x{0D44}\x{0D46}-\x{0D48}\x{0E30}-\x{0E3A}\x{0E47}-\x{0E4E}\x{0EB1}-\x{0EBC}\x{0EC8}-\x{0ECD}]|{SPLET}",
    ),
    ("WORD", r"(?:{LETTER})(?:{LETTER}|{DIGIT})*(?:[.!?](?:{LETTER})(?:{LETTER}|{DIGIT})*)*"),
    // 3.4.1 still has the 2009 THING: no numbers with decimals around hyphens.
    ("THING", r"(?:[dDoOlL]{APOSETCETERA}{ALNUM})?{ALNUM}+(?:{HYPHEN}(?:[dDoOlL]{APOSETCETERA}{ALNUM})?{ALNUM}+)*"),
    ("THINGA", r"[A-Z]+(?:(?:[+&]|{SPAMP})[A-Z]+)+"),
    ("THING3", r"[A-Za-z0-9]+(?:-[A-Za-z]+){0,2}(?:\\?/[A-Za-z0-9]+(?:-[A-Za-z]+){0,2}){1,2}"),
    ("APOS", r"['\x{0092}\x{2019}\x{00B4}]|&(?i:apos);"),
    ("APOSETCETERA", r"{APOS}|[`\x{0091}\x{2018}\x{201B}]"),
    ("HTHING", r"[A-Za-z0-9][A-Za-z0-9.,\x{00AD}]*(?:-(?:[A-Za-z0-9\x{00AD}]+|{ACRO2}\.))+"),
    ("REDAUX", r"{APOS}(?:[msdMSD]|(?i:re|ve|ll))"),
    ("SWORD", r"[A-Za-z\x{00AD}]*[A-MO-Za-mo-z]\x{00AD}*"),
    ("SREDAUX", r"(?i:n){APOSETCETERA}(?i:t)"),
    (
        "APOWORD",
        r"{APOS}(?i:n)(?:{APOS})?|[lLdDjJ]{APOS}|(?i:dunkin){APOS}|(?i:somethin){APOS}|(?i:ol){APOS}|{APOS}(?i:em)|(?i:diff){APOSETCETERA}(?i:rent)|[A-HJ-XZn]{APOSETCETERA}\p{L}{2}\p{L}*|{APOS}[2-9]0(?i:s)|{APOS}(?i:till?)|\p{L}\p{L}*[aeiouyAEIOUY]{APOSETCETERA}[aeiouA-Z]\p{L}*|{APOS}(?i:cause)|(?i:cont'd)\.?|(?i:nor'easter|c'mon|e'er|s'mores|ev'ry|li'l|nat'l)|(?i:o){APOSETCETERA}(?i:o)",
    ),
    ("APOWORD2", r"(?i:y){APOS}"),
    ("FULLURL", r#"(?i:https?)://[^ \t\n\f\r"<>|()]+[^ \t\n\f\r"<>|.!?(){},\-]"#),
    (
        "LIKELYURL",
        r#"(?:(?:(?i:www)\.(?:[^ \t\n\f\r"<>|.!?(){},]+\.)+[a-zA-Z]{2,4})|(?:(?:[^ \t\n\f\r"`'<>|.!?(){}\x{2C}-\x{5F}$]+\.)+(?i:com|net|org|edu)))(?:/[^ \t\n\f\r"<>|()]+[^ \t\n\f\r"<>|.!?(){},\-])?"#,
    ),
    // The 3.4.1 EMAIL: anything up to `@`, then a loose domain.
    (
        "EMAIL",
        r#"(?:&(?i:lt);|<)?[a-zA-Z0-9][^ \t\n\f\r"<>|()\x{00A0}{}]*@(?:[^ \t\n\f\r"<>|(){}.\x{00A0}]+\.)*[^ \t\n\f\r"<>|(){}\[\].,\x{00A0}]+(?:&(?i:gt);|>)?"#,
    ),
    (
        "TWITTER",
        r"[@\x{FF20}][a-zA-Z_][a-zA-Z_0-9]*|[#\x{FF03}](?:{LETTER})(?:{LETTER}|{DIGIT}|_)*(?:{LETTER}|{DIGIT})",
    ),
    ("ABMONTH", r"(?i:Jan|Feb|Mar|Apr|Jun|Jul|Aug|Sep|Sept|Oct|Nov|Dec)"),
    ("ABDAYS", r"(?i:Mon|Tue|Tues|Wed|Thu|Thurs|Fri)"),
    (
        "ABSTATE",
        r"(?i:Ala|Ariz)|[A](?i:z)|[A](?i:rk)|(?i:Calif|Colo|Conn|Ct|Dak)|[D](?i:el)|(?i:Fla|Ga)|[I](?i:ll)|(?i:Ind|Kans?|Ky)|[L](?i:a)|[M](?i:ass)|(?i:Md|Mich|Minn)|[M](?i:iss)|(?i:Mo|Mont|Neb|Nev|Okla)|[O](?i:re)|[P](?i:a)|(?i:Penn|Tenn)|[T](?i:ex)|(?i:Va|Vt)|[W](?i:ash)|(?i:Wisc?|Wyo)",
    ),
    ("ABCOMP", r"(?i:Inc|Cos?|Corp|Pp?t[ye]s?|Ltd|Plc|Rt|Bancorp|Bhd|Assn|Univ|Intl|Sys)"),
    ("ABNUM", r"(?i:tel|est|ext|sq)"),
    ("ABPTIT", r"(?i:Jr|Sr|Bros|(?:Ed|Ph)\.D|Blvd|Rd|Esq)"),
    ("ABBREV1", r"(?:{ABMONTH}|{ABDAYS}|{ABSTATE}|{ABCOMP}|{ABNUM}|{ABPTIT}|(?i:etc|al|seq|Bldg))\."),
    (
        "ACRO",
        r"[A-Za-z](?:\.[A-Za-z])*|(?i:Canada|Sino|Korean|EU|Japan|non)-(?i:U\.S)|(?i:U\.S\.-)(?i:U\.K|U\.S\.S\.R)",
    ),
    (
        "ACRO2",
        r"[A-Za-z](?:\.[A-Za-z])+|(?i:Canada|Sino|Korean|EU|Japan|non)-(?i:U\.S)|(?i:U\.S\.-)(?i:U\.K|U\.S\.S\.R)",
    ),
    (
        "ABTITLE",
        r"(?i:Mr|Mrs|Ms|Mx)|[M](?i:iss)|(?i:Drs?|Profs?|Sens?|Reps?|Attys?|Lt|Col|Gen|Messrs|Govs?|Adm|Rev|Maj|Sgt|Cpl|Pvt|Capt|Ste?|Ave|Pres|Lieut|Rt|Hon|Brig|Co?mdr|Pfc|Spc|Supts?|Det|Mt|Ft|Adj|Adv|Asst|Assoc|Ens|Insp|Mlle|Mme|Msgr|Sfc)",
    ),
    ("ABCOMP2", r"(?i:Invt|Elec|Natl|M[ft]g|Dept)"),
    ("ABBREV4", r"{ABTITLE}|(?i:vs)|[v]|(?i:Alex|Wm|Jos|Cie|a\.k\.a|cf|TREAS|Ph)|{ACRO}|{ABCOMP2}"),
    ("ABBREV2", r"(?:{ABBREV4})\."),
    ("ACRONYM", r"(?:{ACRO})\."),
    ("ABBREV3", r"(?i:ca|figs?|prop|nos?|sect?s?|arts?|paras?|bldg|pp|op|rs)\.|[P][t]\."),
    (
        "SENTFINAL_WORDS",
        r"[A](?i:bout)|[A](?i:ccording)|[A](?i:dditionally)|[A](?i:fter)|[A](?i:n)|[A]|[A](?i:s)|[A](?i:t)|[B](?i:ut)|[E](?i:arlier)|[H](?i:e)|[H](?i:er)|[H](?i:ere)|[H](?i:owever)|[I](?i:f)|[I](?i:n)|[I](?i:t)|[L](?i:ast)|[M](?i:any)|[M](?i:ore)|[M](?i:r)\.|[M](?i:s)\.|[N](?i:ow)|[O](?i:nce)|[O](?i:ne)|[O](?i:ther)|[O](?i:ur)|[S](?i:he)|[S](?i:ince)|[S](?i:o)|[S](?i:ome)|[S](?i:uch)|[T](?i:hat)|[T](?i:he)|[T](?i:hen)|[T](?i:here)|[T](?i:hese)|[T](?i:hey)|[T](?i:his)|[W](?i:e)|[W](?i:hen)|[W](?i:hile)|[W](?i:hat)|[Y](?i:et)|[Y](?i:ou)",
    ),
    (
        "PHONE",
        r"(?:\([0-9]{2,3}\)[ \x{00A0}]?|(?:\+\+?)?(?:[0-9]{2,4}[\- \x{00A0}])?[0-9]{2,4}[\- \x{00A0}])[0-9]{3,4}[\- \x{00A0}]?[0-9]{3,5}|(?:(?:\+\+?)?[0-9]{2,4}\.)?[0-9]{2,4}\.[0-9]{3,4}\.[0-9]{3,5}",
    ),
    ("HYPHEN", r"[\-_\x{058A}\x{2010}\x{2011}]"),
    ("LDOTS", r"\.\.\.+|[\x{0085}\x{2026}]"),
    ("SPACEDLDOTS", r"\.[ \x{00A0}](?:\.[ \x{00A0}])+\."),
    ("FNMARKS", r"@+|#+|_+"),
    ("ASTS", r"\*+|(?:\\\*){1,3}"),
    ("INSENTP", r"[,;:\x{3001}]"),
    ("QUOTES", r"{APOS}|[`\x{2018}-\x{201F}\x{0082}\x{0084}\x{0091}-\x{0094}\x{2039}\x{203A}\x{00AB}\x{00BB}]{1,2}"),
    ("DBLQUOT", r#""|&(?i:quot);|[`'\x{0091}\x{0092}\x{2018}\x{2019}]'"#),
    (
        "TBSPEC",
        r"-(?i:RRB|LRB|RCB|LCB|RSB|LSB)-|(?i:C\.D\.s|pro-|anti-|S&P-500|S&amp;P-500|S&Ls|S&amp;Ls)|(?i:Cap){APOS}(?i:n)|(?i:c){APOS}(?i:est)",
    ),
    ("TBSPEC2", r"{APOS}[0-9][0-9]"),
    ("SMILEY", r"[<>]?[:;=][\-o*']?[()DPdpO\\{@|\[\]]"),
    (
        "MISCSYMBOL",
        r"[+%&~\^|\\\x{00A6}\x{00A7}\x{00A8}\x{00A9}\x{00AC}\x{00AE}\x{00AF}\x{00B0}-\x{00B3}\x{00B4}-\x{00BA}\x{00D7}\x{00F7}\x{0387}\x{05BE}\x{05C0}\x{05C3}\x{05C6}\x{05F3}\x{05F4}\x{0600}-\x{0603}\x{0606}-\x{060A}\x{060C}\x{0614}\x{061B}\x{061E}\x{066A}\x{066D}\x{0703}-\x{070D}\x{07F6}\x{07F7}\x{07F8}\x{0964}\x{0965}\x{0E4F}\x{1FBD}\x{2016}\x{2017}\x{2020}-\x{2025}\x{2030}-\x{2038}\x{203B}\x{203C}\x{2043}\x{203E}-\x{2042}\x{2044}\x{207A}-\x{207F}\x{208A}-\x{208E}\x{2100}-\x{214F}\x{2190}-\x{21FF}\x{2200}-\x{2BFF}\x{3001}-\x{3006}\x{3008}-\x{3020}\x{30FB}\x{FF01}-\x{FF0F}\x{FF1A}-\x{FF20}\x{FF3B}-\x{FF40}\x{FF5B}-\x{FF65}]",
    ),
];

/// `(head, trailing context, action)` in JFlex rule order.
const RULES: &[(&str, Option<&str>, Action)] = &[
    (r"(?i:c)\+\+|(?i:c|f)#", None, Action::Keep),
    (r"(?i:cannot)|'(?i:twas)", None, Action::PushBack(3)),
    (r"{APOS}(?i:tis)|(?i:gonna|gotta|lemme|gimme|wanna)", None, Action::PushBack(2)),
    (r"{SGML1}", None, Action::Sgml),
    (r"{SPMDASH}", None, Action::Replace("--")),
    (r"{SPAMP}", None, Action::Ampersand),
    (r"{SPPUNC}", None, Action::Keep),
    (r"{WORD}", Some(r"{REDAUX}"), Action::RemoveSoftHyphens),
    (r"{SWORD}", Some(r"{SREDAUX}"), Action::RemoveSoftHyphens),
    (r"{WORD}", None, Action::RemoveSoftHyphens),
    (r"{APOWORD}", None, Action::Quote(false)),
    (r"{APOWORD2}", Some(r"\p{L}"), Action::Keep),
    (r"{FULLURL}", None, Action::Keep),
    (r"{LIKELYURL}", None, Action::Keep),
    (r"{EMAIL}", None, Action::Keep),
    (r"{TWITTER}", None, Action::Keep),
    (r"{REDAUX}", Some(r"[^A-Za-z]"), Action::Quote(false)),
    (r"{SREDAUX}", Some(r"[^A-Za-z]"), Action::Quote(false)),
    (r"{DATE}", None, Action::Keep),
    (r"{NUMBER}", None, Action::RemoveSoftHyphens),
    (r"{SUBSUPNUM}", None, Action::Keep),
    (r"{FRAC}", None, Action::NonBreakingSpace),
    (r"{FRAC2}", None, Action::Fraction),
    (r"{TBSPEC}", None, Action::Ampersand),
    (r"{THING3}", None, Action::Keep),
    (r"{DOLSIGN}", None, Action::Keep),
    (r"{DOLSIGN2}", None, Action::Currency),
    (r"{ACRONYM}", Some(r"{SPACENLS}(?:{SENTFINAL_WORDS})(?:{SPACENL}|[?!])"), Action::Acronym),
    (r"{ABBREV3}", Some(r"(?:{SPACENL})?\p{Nd}"), Action::Keep),
    (r"(?i:pt[ey]|co)\.", Some(r"{SPACE}(?i:ltd|lim)"), Action::Keep),
    (r"{ABBREV1}", Some(r"{SENTEND1}"), Action::Abbrev1),
    (r"{ABBREV1}", Some(r"(?s:..)"), Action::Keep),
    (r"{ABBREV1}", None, Action::Abbrev1),
    (r"{ABBREV2}", None, Action::Keep),
    (r"{ABBREV4}", Some(r"{SPACE}"), Action::Keep),
    (r"{ACRO}", Some(r"{SPACENL}"), Action::Keep),
    (r"{TBSPEC2}", Some(r"{SPACENL}"), Action::Keep),
    (r"{WORD}\.", Some(r"{INSENTP}"), Action::RemoveSoftHyphens),
    (r"{PHONE}", None, Action::Phone),
    (r"{DBLQUOT}", Some(r"[\p{Alphabetic}\p{Nd}$]"), Action::Quote(true)),
    (r"{DBLQUOT}", None, Action::Quote(false)),
    (r"\x7F", None, Action::Skip),
    (r"<|&(?i:lt);", None, Action::Replace("<")),
    (r">|&(?i:gt);", None, Action::Replace(">")),
    (r"{SMILEY}", Some(r"[^\p{Alphabetic}\p{Nd}]"), Action::Smiley),
    (r"\{", None, Action::Replace("-LCB-")),
    (r"\}", None, Action::Replace("-RCB-")),
    (r"\[", None, Action::Replace("-LSB-")),
    (r"\]", None, Action::Replace("-RSB-")),
    (r"\(", None, Action::Replace("-LRB-")),
    (r"\)", None, Action::Replace("-RRB-")),
    (r"-+", None, Action::Hyphens),
    (r"{LDOTS}", Some(r"\.{SPACENLS}\p{L}"), Action::Ellipsis),
    (r"{SPACEDLDOTS}", Some(r"{SPACE}\.{SPACENLS}\p{L}"), Action::Ellipsis),
    (r"{LDOTS}|{SPACEDLDOTS}", None, Action::Ellipsis),
    (r"{FNMARKS}", None, Action::Keep),
    (r"{ASTS}", None, Action::Keep),
    (r"{INSENTP}", None, Action::Keep),
    (r"[?!]+", None, Action::Keep),
    (r"[.\x{00A1}\x{00BF}\x{037E}\x{0589}\x{061F}\x{06D4}\x{0700}-\x{0702}\x{07FA}\x{3002}]", None, Action::Keep),
    (r"=", None, Action::Keep),
    (r"/", None, Action::Keep),
    (r"{HTHING}", None, Action::RemoveSoftHyphens),
    (r"{HTHING}\.", Some(r"{INSENTP}"), Action::RemoveSoftHyphens),
    (r"{THING}\.", Some(r"{INSENTP}"), Action::Keep),
    (r"{THING}", None, Action::Keep),
    (r"{THINGA}\.", Some(r"{INSENTP}"), Action::Ampersand),
    (r"{THINGA}", None, Action::Ampersand),
    (r"'", Some(r"[A-Za-z][^ \t\n\r\x{00A0}]"), Action::Quote(true)),
    (r"{QUOTES}", None, Action::Quote(false)),
    (r"{REDAUX}", None, Action::Quote(false)),
    (r"{SREDAUX}", None, Action::Quote(false)),
    (r"<<|>>", None, Action::Keep),
    (r"{MISCSYMBOL}", None, Action::Keep),
    (r"\x00|{SPACES}|[\x{200B}\x{200E}-\x{200F}\x{FEFF}]", None, Action::Skip),
    (r"{NEWLINE}", None, Action::Newline),
    (r"&(?i:nbsp);", None, Action::Skip),
];

/// Replaces every `{NAME}` macro reference by its (grouped) definition.
fn expand(pattern: &str) -> Result<String, String> {
    let mut out = String::with_capacity(pattern.len());
    let mut rest = pattern;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        let close = after.find('}');
        let name = close.map(|c| &after[..c]);
        let escape = out.ends_with("\\p") || out.ends_with("\\P") || out.ends_with("\\x");
        match name {
            // `\p{L}` and `\x{00A0}` are regex syntax, not macro references.
            Some(n)
                if !escape
                    && !n.is_empty()
                    && n.chars().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
                    && n.starts_with(|c: char| c.is_ascii_uppercase()) =>
            {
                let body = MACROS
                    .iter()
                    .find(|(k, _)| *k == n)
                    .map(|(_, v)| *v)
                    .ok_or_else(|| format!("unknown lexer macro {{{n}}}"))?;
                out.push_str("(?:");
                out.push_str(&expand(body)?);
                out.push(')');
                rest = &after[n.len() + 1..];
            }
            _ => {
                out.push('{');
                rest = after;
            }
        }
    }
    out.push_str(rest);
    Ok(out)
}

/// Compiles the rule table (done once per process).
pub(crate) fn rules() -> Result<Vec<Rule<Action>>, String> {
    RULES
        .iter()
        .map(|(head, trail, action)| {
            let trail = trail.map(expand).transpose()?;
            Rule::new(&expand(head)?, trail.as_deref(), *action)
        })
        .collect()
}
